"""The indexed binary heap of the fields' re-march kernels (numba, `cache=True`):
keys `hk`, payloads `hp` (a node index, with flag bits above `NODE_MASK` where a kernel
tags its entries), and `pos[node]`, the node's slot. Entries order by key, then
payload, so equal keys pop in a fixed order: the marches are deterministic."""

from __future__ import annotations

import numpy as np
from numba import njit

FLAG = np.int64(1) << np.int64(40)  # the lowest flag bit a payload may carry
NODE_MASK = FLAG - 1  # payload & NODE_MASK: the node


@njit(cache=True, inline="always")
def sift_up(hk, hp, pos, i, key, payload):
    """Place (key, payload) at slot i or above, moving larger parents down; `pos`
    follows every node moved."""
    while i > 0:
        j = (i - 1) >> 1
        if hk[j] < key or (hk[j] == key and hp[j] <= payload):
            break
        hk[i] = hk[j]
        hp[i] = hp[j]
        pos[hp[i] & NODE_MASK] = i
        i = j
    hk[i] = key
    hp[i] = payload
    pos[payload & NODE_MASK] = i


@njit(cache=True, inline="always")
def sift_down(hk, hp, pos, n, i, key, payload):
    """Place (key, payload) at slot i or below in the heap of n entries, moving smaller
    children up."""
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        if c + 1 < n and (hk[c + 1] < hk[c] or (hk[c + 1] == hk[c] and hp[c + 1] < hp[c])):
            c += 1
        if key < hk[c] or (key == hk[c] and payload <= hp[c]):
            break
        hk[i] = hk[c]
        hp[i] = hp[c]
        pos[hp[i] & NODE_MASK] = i
        i = c
    hk[i] = key
    hp[i] = payload
    pos[payload & NODE_MASK] = i


@njit(cache=True, inline="always")
def push(hk, hp, pos, n, key, payload):
    """Push (key, payload) on the heap of n entries (a node has at most one entry);
    returns n + 1, or -1 when the heap is full."""
    if n < 0 or n == hk.size:
        return -1
    sift_up(hk, hp, pos, n, key, payload)
    return n + 1
