"""Per-pair contact history that survives neighbour-list rebuilds.

The history array has one row per listed pair (columns compose.HIST_FIELDS) and is keyed by
key = i N + j (i < j), which is sorted because the pair list is. On a rebuild the rows of pairs
present in both lists are carried over; new pairs start from zeros. A *bonded* pair missing from
the new list means the search distance did not cover the contact: that raises.
"""
import numpy as np

from .contact.compose import HIST_SIZE


def empty_history(n_pairs):
    """Zero history (no contacts) for ``n_pairs`` pairs, shape (P, HIST_SIZE)."""
    return np.zeros((n_pairs, HIST_SIZE), dtype=np.float64)


def merge_history(old_keys, old_hist, new_keys):
    """History rows for ``new_keys`` (sorted int64), copied from (old_keys, old_hist) where the
    key exists. Raises ValueError if a bonded old pair has no new row."""
    new_hist = empty_history(new_keys.shape[0])
    if old_keys.shape[0] == 0:
        return new_hist
    if new_keys.shape[0] == 0:
        found = np.zeros(old_keys.shape[0], dtype=bool)
    else:
        pos = np.searchsorted(new_keys, old_keys)
        pos_c = np.minimum(pos, new_keys.shape[0] - 1)
        found = new_keys[pos_c] == old_keys
        new_hist[pos_c[found]] = old_hist[found]
    lost = (~found) & (old_hist[:, HIST_SIZE - 1] != 0.0)
    if lost.any():
        k = int(np.argmax(lost))
        raise ValueError(f"bonded pair key {int(old_keys[k])} dropped from the neighbour list: "
                         "search gap smaller than the contact reach")
    return new_hist
