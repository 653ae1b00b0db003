"""Compiled line scanners of :mod:`reshadow.surface.hidden`.

Kept at module level (not built inside a function) so that numba's on-disk
cache finds them again in the next process instead of recompiling.
"""

from reshadow.jit import numba


@numba.njit(cache=True)
def fit_end(w, lab, lo, hi, k):
    # Least-squares line of w over the k pixels ending at `hi` (inclusive),
    # all in [lo, hi]; returns (w at hi, slope per pixel toward +index)
    n = min(k, hi - lo + 1)
    st = hi - n + 1
    if n == 1:
        return w[hi], 0.0
    mt = 0.0
    mw = 0.0
    for i in range(st, hi + 1):
        mt += i
        mw += w[i]
    mt /= n
    mw /= n
    sxy = 0.0
    sxx = 0.0
    for i in range(st, hi + 1):
        sxy += (i - mt) * (w[i] - mw)
        sxx += (i - mt) ** 2
    b = sxy / sxx
    return mw + b * (hi - mt), b


@numba.njit(cache=True)
def scan(w, lab, ratio, margin, k, reach, out_w, out_lab, out_kind, out_gap):
    # One line (w: inverse depth, 0 = no depth), forward direction only:
    # from the end of each labelled run into the nearer pixels after it
    n = len(w)
    i = 0
    while i < n:
        if lab[i] <= 0:
            i += 1
            continue
        L = lab[i]
        s = i
        while i + 1 < n and lab[i + 1] == L:
            i += 1
        e = i  # run of L is [s, e]
        i += 1
        if e + 1 >= n or w[e + 1] <= w[e] * ratio:
            continue  # no occluding edge after the run
        # Gap of nearer pixels (any label but L, all with depth)
        g = e + 1
        while g < n and lab[g] != L and w[g] > 0:
            g += 1
        we, be = fit_end(w, lab, s, e, k)
        bridge = g < n and lab[g] == L
        if bridge:
            s2 = g
            e2 = g
            while e2 + 1 < n and lab[e2 + 1] == L:
                e2 += 1
            # fit of the far run, reversed so its end is at s2
            m = min(k, e2 - s2 + 1)
            rw = w[s2 : s2 + m][::-1].copy()
            wf, _ = fit_end(rw, lab, 0, m - 1, k)
            ok = True
            for j in range(e + 1, g):
                t = (j - e) / (g - e)
                h = we + t * (wf - we)
                if not (h > 0 and h * (1.0 + margin) < w[j]):
                    ok = False
                    break
            if ok:
                gap = g - e - 1
                for j in range(e + 1, g):
                    t = (j - e) / (g - e)
                    h = we + t * (wf - we)
                    better = out_kind[j] < 2 or (out_kind[j] == 2 and out_gap[j] > gap)
                    if out_lab[j] != L and out_kind[j] > 0:
                        better = h < out_w[j]  # nearest hidden layer
                    if better:
                        out_w[j] = h
                        out_lab[j] = L
                        out_kind[j] = 2
                        out_gap[j] = gap
                continue
        # One-sided reach
        lim = reach if reach >= 0 else e - s + 1
        gap = g - e - 1
        for j in range(e + 1, min(g, e + 1 + lim)):
            h = we + be * (j - e)
            if not (h > 0 and h * (1.0 + margin) < w[j]):
                break
            if out_kind[j] == 0:
                better = True
            elif out_lab[j] != L:
                better = h < out_w[j]
            else:
                better = out_kind[j] == 1 and out_gap[j] > gap
            if better:
                out_w[j] = h
                out_lab[j] = L
                out_kind[j] = 1
                out_gap[j] = gap


@numba.njit(cache=True)
def scan_all(w, lab, ratio, margin, k, reach, out_w, out_lab, out_kind, out_gap):
    # Rows and columns, both directions (a reversed view scans backward)
    h, wd = w.shape
    for r in range(h):
        scan(w[r], lab[r], ratio, margin, k, reach,
             out_w[r], out_lab[r], out_kind[r], out_gap[r])  # fmt: skip
        scan(w[r, ::-1], lab[r, ::-1], ratio, margin, k, reach,
             out_w[r, ::-1], out_lab[r, ::-1], out_kind[r, ::-1],
             out_gap[r, ::-1])  # fmt: skip
    for c in range(wd):
        scan(w[:, c], lab[:, c], ratio, margin, k, reach,
             out_w[:, c], out_lab[:, c], out_kind[:, c], out_gap[:, c])  # fmt: skip
        scan(w[::-1, c], lab[::-1, c], ratio, margin, k, reach,
             out_w[::-1, c], out_lab[::-1, c], out_kind[::-1, c],
             out_gap[::-1, c])  # fmt: skip
