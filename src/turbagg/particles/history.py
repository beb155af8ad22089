"""Per-pair contact history that survives neighbour-list rebuilds.

The history array has one row per listed pair (columns compose.HIST_FIELDS) and is keyed by
key = i N + j (i < j), which is sorted because the pair list is. On a rebuild the rows of pairs
present in both lists are carried over (:func:`carry_rows` carries other per-pair arrays the same
way); new pairs start from zeros. A *bonded* pair missing from
the new list means the search distance did not cover the contact: that raises.
"""
import numpy as np

from .contact.compose import H_BONDED, HIST_SIZE


def empty_history(n_pairs):
    """Zero history (no contacts) for ``n_pairs`` pairs, shape (P, HIST_SIZE)."""
    return np.zeros((n_pairs, HIST_SIZE), dtype=np.float64)


def match_keys(old_keys, new_keys, xp=np):
    """(pos, found): for each old key (sorted int64) whether it is among the new keys (sorted)
    and, where found, its row ``pos`` in the new list (arrays of the library ``xp``, here and
    below: NumPy, or CuPy on the device)."""
    if old_keys.shape[0] == 0 or new_keys.shape[0] == 0:
        return xp.zeros(old_keys.shape[0], dtype=xp.int64), xp.zeros(old_keys.shape[0], dtype=bool)
    pos = xp.minimum(xp.searchsorted(new_keys, old_keys), new_keys.shape[0] - 1)
    return pos, new_keys[pos] == old_keys


def carry_rows(old, pos, found, n_new, xp=np):
    """Rows of ``old`` (P_old, ...) moved to their new positions (:func:`match_keys`) in an
    array of ``n_new`` rows; rows of pairs new to the list are zero."""
    new = xp.zeros((n_new,) + old.shape[1:], dtype=old.dtype)
    new[pos[found]] = old[found]
    return new


def merge_history(old_keys, old_hist, new_keys, xp=np):
    """History rows for ``new_keys`` (sorted int64), copied from (old_keys, old_hist) where the
    key exists. Raises ValueError if a bonded old pair has no new row."""
    pos, found = match_keys(old_keys, new_keys, xp)
    new_hist = carry_rows(old_hist, pos, found, new_keys.shape[0], xp)
    lost = (~found) & (old_hist[:, H_BONDED] != 0.0)
    if bool(lost.any()):
        k = int(xp.argmax(lost))
        raise ValueError(f"bonded pair key {int(old_keys[k])} dropped from the neighbour list: "
                         "search gap smaller than the contact reach")
    return new_hist
