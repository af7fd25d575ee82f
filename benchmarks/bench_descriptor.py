"""Benchmark 1: descriptor throughput, joint positions -> TangleTable, on close-contact postures.

In: the tangled frames of the contact sample clips (headlock x3, hug, piggyback, walk_assist)
and the real CMU capture 18_02/19_02 (skipped with a note when ../shared/data/cmu is absent),
perturbed (:func:`common.perturbed_frames`: random rigid motion, ~2 cm joint noise) into
10^3, 10^4, 10^5 distinct frames. Out: tables of frames/s (best of repeats, one core), the
share of frames tangled and elements per frame; the same-run baselines with the ratio: the
descriptor a user would write from the library's readable numpy functions
(:func:`reference.numpy_describe`, per frame and batched; it is also the unfiltered
computation the timed describe output is checked against), the cell-by-cell Python reference
of :mod:`reference` and Topoly's ``gln``; the cross-checks; and a stage profile of describe
(:mod:`profile_descriptor`).
"""

from __future__ import annotations

import contextlib
import os
import time

import numpy as np

from common import Table, best_of, best_of_clocks, close_contact_pool, cmu_pool, log, percent, perturbed_frames, verdict

TARGET_FPS = 20_000
TARGET_RATIO = 100


@contextlib.contextmanager
def _quiet_fd():
    """Silence stdout/stderr at the file-descriptor level (topoly prints from C++)."""
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _chains(pos: np.ndarray, path: int) -> list[list[float]]:
    from tangleidx import body

    n = body.PATH_LENGTH[path]
    return pos[body.PATH_JOINT[path, : n + 1]].tolist()


def _quadrature_gln(chain_a, chain_b) -> float:
    """Eq. 1 by adaptive quadrature over every segment pair (independent of both codes)."""
    from scipy import integrate

    total = 0.0
    a, b = np.asarray(chain_a), np.asarray(chain_b)
    for i in range(len(a) - 1):
        p0, dp = a[i], a[i + 1] - a[i]
        for j in range(len(b) - 1):
            q0, dq = b[j], b[j + 1] - b[j]
            c = np.cross(dp, dq)

            def f(t, s):
                r = p0 + s * dp - q0 - t * dq
                return float(c @ r) / float(r @ r) ** 1.5
            total += integrate.dblquad(f, 0, 1, 0, 1, epsabs=1e-12, epsrel=1e-11)[0]
    return total / (4 * np.pi)


def _topoly_section(pos_a, pos_b, n_frames, n_full, ours_fps, results):
    """Topoly baselines and cross-checks; returns (table, notes)."""
    try:
        import topoly
    except Exception as exc:  # not installed, or fails to import
        return None, [f"Topoly skipped: cannot import topoly ({type(exc).__name__}: {exc}); "
                      "install the bench extra: pip install -e .[bench]"]
    from tangleidx import body
    from tangleidx.gli import path_pair_matrices, segment_matrix

    mats = path_pair_matrices(segment_matrix(pos_a[:n_frames], pos_b[:n_frames]))
    ours_sum = mats.sum(axis=(3, 4))                               # (F, 10, 10)
    chains = [([_chains(pos_a[f], p) for p in range(body.N_PATHS)],
               [_chains(pos_b[f], p) for p in range(body.N_PATHS)]) for f in range(n_frames)]

    def whole():
        return np.array([[[topoly.gln(ca[a], cb[b], precision_output=12) for b in range(body.N_PATHS)]
                          for a in range(body.N_PATHS)] for ca, cb in chains])

    def max_scan():
        return [[[topoly.gln(ca[a], cb[b], maxGLN=True, precision_output=12) for b in range(body.N_PATHS)]
                 for a in range(body.N_PATHS)] for ca, cb in chains]

    def full_tables(frames):
        # Every block's GLI: for each sub-chain of A's path, topoly's matrix of GLN against
        # every sub-chain of B's path (topoly ignores chain1_boundary when chain2 is given,
        # so the sub-chain of A is passed as its own points).
        out = []
        for ca, cb in chains[:frames]:
            for a in range(body.N_PATHS):
                m = body.PATH_LENGTH[a]
                for b in range(body.N_PATHS):
                    for i0 in range(m):
                        for i1 in range(i0, m):
                            out.append(topoly.gln(ca[a][i0:i1 + 2], cb[b], matrix=True, precision_output=12))
        return out

    with _quiet_fd():
        t_whole, g_whole = best_of(whole, 1)
        t_max, g_max = best_of(max_scan, 1)
        t_full, tables = best_of(lambda: full_tables(n_full), 1) if n_full else (float("nan"), [])
    rows = Table("Descriptor baseline (c): Topoly gln on the same path-pair polylines (~0.7 ms a Python call)",
                 ["scan", "frames", "calls/frame", "frames/s", "tangleidx/topoly"])
    fps_whole, fps_max = n_frames / t_whole, n_frames / t_max
    rows.add("whole-chain GLN (1 call per path pair)", n_frames, 100, fps_whole, ours_fps / fps_whole)
    rows.add("maxGLN: all sub-chain pairs (1 call per path pair)", n_frames, 100, fps_max, ours_fps / fps_max)
    calls_full = sum(int(body.PATH_LENGTH[a] * (body.PATH_LENGTH[a] + 1) // 2) * body.N_PATHS
                     for a in range(body.N_PATHS))
    if n_full:
        fps_full = n_full / t_full
        rows.add("every block's GLI (matrix per sub-chain of A)", n_full, calls_full, fps_full, ours_fps / fps_full)
    results["topoly"] = {"frames": n_frames, "whole_fps": fps_whole, "max_fps": fps_max,
                         "full_fps": n_full / t_full if n_full else None, "full_frames": n_full}

    # Cross-checks: whole-chain GLN = sum of our path-pair matrix; maxGLN > 0.5 = a subtangle.
    diff = np.abs(g_whole - ours_sum)
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    within = float((diff <= 1e-6).mean())
    notes = [f"Cross-check, whole-chain GLN: topoly vs the sum of our path-pair matrix on "
             f"{diff.size} path pairs: max |difference| {diff.max():.2e}, median {np.median(diff):.2e}, "
             f"{within:.1%} within 1e-6."]
    try:
        f, a, b = worst
        q = _quadrature_gln(chains[f][0][a], chains[f][1][b])
        notes.append(f"  Worst path pair (frame {f}, {body.PATH_PAIR_NAMES[a * 10 + b]}): ours "
                     f"{ours_sum[worst]:+.9f}, topoly {g_whole[worst]:+.9f}, adaptive quadrature of "
                     f"Eq. 1 {q:+.9f} -> |ours - quadrature| {abs(ours_sum[worst] - q):.1e}, "
                     f"|topoly - quadrature| {abs(g_whole[worst] - q):.1e}.")
        results["topoly"]["worst"] = {"ours": float(ours_sum[worst]), "topoly": float(g_whole[worst]),
                                      "quadrature": q}
    except ImportError:
        notes.append("  (scipy absent: no quadrature arbitration)")
    results["topoly"].update(max_abs_diff=float(diff.max()), median_abs_diff=float(np.median(diff)),
                             share_within_1e6=within)
    from reference import library_subtangles
    ours_tangled = np.zeros((n_frames, 10, 10), bool)
    for f in range(n_frames):
        for pp in library_subtangles(pos_a[f], pos_b[f]):
            ours_tangled[f, pp // 10, pp % 10] = True
    tmax = np.array([[[abs(x[0]) for x in row] for row in fr] for fr in g_max])
    clear = np.abs(tmax - 0.5) > 2e-3          # topoly's error is ~1e-3 at most (above)
    agree = (tmax > 0.5) == ours_tangled
    notes.append(f"Cross-check, subtangle present (topoly maxGLN |GLN| > 0.5 vs our minimal "
                 f"subtangles non-empty): {int(agree[clear].sum())}/{int(clear.sum())} path pairs agree "
                 f"({int((~clear).sum())} within 2e-3 of the threshold left out).")
    if n_full:
        # topoly's block table for the first path pair of frame 0 against ours.
        from tangleidx.subtangles import block_sums
        m, n = body.PATH_LENGTH[0], body.PATH_LENGTH[0]
        ref = block_sums(mats[0, 0, 0, :m, :n])
        k, dev = 0, 0.0
        for i0 in range(m):
            for i1 in range(i0, m):
                t = np.asarray(tables[k])
                k += 1
                for j0 in range(n):
                    for j1 in range(j0, n):
                        dev = max(dev, abs(t[j0, j1 + 1] - ref[i0, i1, j0, j1]))
        notes.append(f"Check, block table: topoly's block GLIs vs our block sums on path pair "
                     f"{body.PATH_PAIR_NAMES[0]} of frame 0: max |difference| {dev:.1e}.")
    return rows, notes


def run(quick: bool, results: dict) -> list[Table]:
    import tangleidx
    from profile_descriptor import STAGES, profile_describe
    from reference import library_subtangles, reference_frame

    sizes = [1_000, 10_000] if quick else [1_000, 10_000, 100_000]
    repeats = {1_000: 3, 10_000: 1, 100_000: 2} if quick else {1_000: 5, 10_000: 3, 100_000: 2}
    log("descriptor: loading the close-contact pool")
    pool = close_contact_pool()
    cmu = cmu_pool()
    tangleidx.describe(pool.pos_a[:8], pool.pos_b[:8])    # load the compiled kernels
    res = results.setdefault("descriptor", {})
    # Sanity check of the code being timed: the compiled GLI matrix against the numpy
    # closed form (tangleidx.gli.segment_gli) on a few frames.
    from tangleidx import body
    from tangleidx.gli import segment_gli, segment_matrix as _sm
    pa, pb = perturbed_frames(pool, 16, seed=3)
    ref = segment_gli(pa[:, body.SEGMENT_START][:, :, None], pa[:, body.SEGMENT_END][:, :, None],
                      pb[:, body.SEGMENT_START][:, None], pb[:, body.SEGMENT_END][:, None])
    dev = float(np.abs(_sm(pa, pb) - ref).max())
    res["gli_self_check"] = dev
    if dev > 1e-9:
        log(f"descriptor: WARNING: segment_matrix differs from segment_gli by {dev:.2e}: "
            "the code being timed is wrong")
    tab = Table("Descriptor throughput: joint positions -> TangleTable, one core (best of repeats)",
                ["frames", "source", "repeats", "seconds", "frames/s", "CPU-time frames/s", "host steal",
                 "tangled share", "elements/frame", "candidate path pairs/frame", "target 20,000/s"],
                note=f"Pool: {len(pool.pos_a)} tangled sample frames ("
                     + ", ".join(f"{k} {v}" for k, v in pool.counts.items())
                     + "), perturbed: random rigid motion + Gaussian joint noise sigma = 1.2 % of the "
                       "head-to-foot length (~2 cm). The verdict is on wall-time frames/s; CPU-time frames/s is "
                       "the same work by this process's CPU clock, which the host's steal (its share of the "
                       "repeats' time shown) does not reach.")
    tab.note += (f"\nSelf-check: compiled GLI matrix vs numpy segment_gli on 16 frames: largest difference "
                 f"{dev:.1e}" + (" -- WRONG, the figures below time broken code." if dev > 1e-9 else "."))
    from tangleidx.descriptor import path_pair_bound
    from tangleidx.gli import segment_matrix
    fps_at = {}
    timed = {}
    for n in sizes:
        pa, pb = perturbed_frames(pool, n, seed=n)
        log(f"descriptor: {n} frames")
        t, t_cpu, steal, table = best_of_clocks(lambda: tangleidx.describe(pa, pb), repeats[n])
        counts = np.diff(table.offsets)
        cand = float((path_pair_bound(segment_matrix(pa[:2000], pb[:2000])) > 0.5).sum(axis=(1, 2)).mean())
        fps = n / t
        fps_at[n] = fps
        timed[n] = (pa, pb, table, n / t_cpu)
        tab.add(n, "samples, tangled", repeats[n], t, fps, n / t_cpu, percent(steal), float((counts > 0).mean()),
                float(counts.mean()), cand, verdict(fps, TARGET_FPS))
        res[str(n)] = {"seconds": t, "fps": fps, "cpu_fps": n / t_cpu, "steal": steal,
                       "tangled_share": float((counts > 0).mean()),
                       "elements_per_frame": float(counts.mean()), "candidates_per_frame": cand}
    notes = []
    if cmu is None:
        notes.append("CMU capture: skipped, ../shared/data/cmu/18_02.bvh + 19_02.bvh absent.")
    else:
        n = 10_000 if not quick else 1_000
        pa, pb = perturbed_frames(cmu, n, seed=7)
        t, t_cpu, steal, table = best_of_clocks(lambda: tangleidx.describe(pa, pb), 3)
        counts = np.diff(table.offsets)
        cand = float((path_pair_bound(segment_matrix(pa, pb)) > 0.5).sum(axis=(1, 2)).mean())
        tab.add(n, "CMU 18_02/19_02", 3, t, n / t, n / t_cpu, percent(steal), float((counts > 0).mean()),
                float(counts.mean()), cand, "")
        res["cmu"] = {"frames": n, "fps": n / t, "cpu_fps": n / t_cpu, "steal": steal,
                      "tangled_share": float((counts > 0).mean())}
        notes.append(f"CMU 18_02/19_02 ({len(cmu.pos_a)} real frames, the two subjects in contact "
                     "but never tangled at threshold 0.5): a contact-but-untangled workload, not counted "
                     "for the target.")
    tab.note += "\n" + "\n".join(notes)
    ours_ref = fps_at[10_000]

    # Baseline (a): the descriptor a user would write from the library's numpy functions, on
    # the first frames of the timed 10^4 run; its tables are the unfiltered computation (all
    # 100 path pairs, no bound) that the timed describe() output must equal.
    from reference import numpy_describe, tables_agree
    n_np = 20 if quick else 60
    pa, pb, timed_table, ours_cpu = timed[10_000]
    pa, pb = pa[:n_np], pb[:n_np]
    timed_table = timed_table.take(np.arange(n_np))
    log(f"descriptor: numpy descriptor on {n_np} frames, per frame and batched")
    np_tab = Table("Descriptor baseline (a): the same pipeline from the library's readable numpy functions",
                   ["implementation", "frames", "seconds", "frames/s", "CPU-time frames/s", "tangleidx/numpy",
                    "tangleidx/numpy by CPU time", "frames equal to timed describe"],
                   note="numpy: gli.segment_gli over all 21 x 21 segment pairs at once (per frame, or over all "
                        "the frames at once: batched), then per frame each of the 100 path pairs' matrices by "
                        "numpy indexing, subtangles.minimal_subtangles (every block at once) on each, and "
                        "tanglelist.untangle on those with a subtangle (benchmarks/reference.py numpy_describe). "
                        "The frames are the first of the timed 10^4-frame run; the last column compares that run's "
                        "describe() output with these unfiltered tables (types, twists and order exact, GLI "
                        "within 1e-9: the numpy and compiled GLI formulas round differently). The ratios are of "
                        "describe's 10^4-frame row; by CPU time they do not depend on what else the host runs.")
    res["numpy"] = {"frames": n_np}
    numpy_describe(pa[:2], pb[:2], batched=False)     # untangle's first call from Python compiles (~30 s)
    for label, batched in (("numpy, per frame", False), ("numpy, batched", True)):
        t_np, t_np_cpu, _, out = best_of_clocks(lambda: numpy_describe(pa, pb, batched=batched), 1)
        same, total = tables_agree(timed_table, out)
        np_tab.add(label, n_np, t_np, n_np / t_np, n_np / t_np_cpu, ours_ref / (n_np / t_np),
                   ours_cpu / (n_np / t_np_cpu), f"{same}/{total}")
        res["numpy"]["batched" if batched else "per_frame"] = {
            "fps": n_np / t_np, "cpu_fps": n_np / t_np_cpu, "ratio": ours_ref / (n_np / t_np),
            "cpu_ratio": ours_cpu / (n_np / t_np_cpu), "agree": same}
        if same != total:
            log(f"descriptor: WARNING: the timed describe() differs from the unfiltered computation on "
                f"{total - same}/{total} frames: the code being timed is wrong")
    np_tab.add("tangleidx.describe, 10^4 frames", 10_000, 10_000 / ours_ref, ours_ref, ours_cpu, 1.0, 1.0, "")

    # Baseline (b): the straightforward reference.
    n_ref = 3 if quick else 30
    pa, pb = perturbed_frames(pool, n_ref, seed=11)
    log(f"descriptor: Python reference on {n_ref} frames")
    t0 = time.perf_counter()
    ref_out = [reference_frame(pa[f], pb[f]) for f in range(n_ref)]
    t_ref = time.perf_counter() - t0
    same = 0
    for f in range(n_ref):
        lib = library_subtangles(pa[f], pb[f])
        if lib.keys() == ref_out[f].keys() and all(
                len(lib[k]) == len(ref_out[f][k]) and np.allclose(np.array(lib[k]), np.array(ref_out[f][k]),
                                                                  rtol=0, atol=1e-9) for k in lib):
            same += 1
    t_ours_small, _ = best_of(lambda: tangleidx.describe(pa, pb), 5)
    base = Table("Descriptor baseline (b): cell-by-cell Python reference (benchmarks/reference.py)",
                 ["implementation", "frames", "seconds", "frames/s", "tangleidx/reference", "target 100x"],
                 note=f"Reference: 441 segment_gli calls per frame in Python loops, every block of every "
                      f"path-pair matrix summed afresh, minimality by brute force over sub-blocks; no "
                      f"merging, no untangling. Its minimal subtangles equal tangleidx's "
                      f"(subtangles.minimal_subtangles) on {same}/{n_ref} frames.")
    fps_ref = n_ref / t_ref
    base.add("reference (Python loops)", n_ref, t_ref, fps_ref, None, None)
    base.add("tangleidx.describe, same frames", n_ref, t_ours_small, n_ref / t_ours_small,
             (n_ref / t_ours_small) / fps_ref, verdict((n_ref / t_ours_small) / fps_ref, TARGET_RATIO))
    base.add("tangleidx.describe, 10^4 frames", 10_000, 10_000 / ours_ref, ours_ref, ours_ref / fps_ref,
             verdict(ours_ref / fps_ref, TARGET_RATIO))
    res["reference"] = {"frames": n_ref, "fps": fps_ref, "ratio": ours_ref / fps_ref, "agree": same}

    # Baseline (c): Topoly.
    n_topo = 3 if quick else 20
    log(f"descriptor: topoly on {n_topo} frames")
    topo_tab, topo_notes = _topoly_section(pa, pb, min(n_topo, n_ref), 0 if quick else 2, ours_ref, res)
    tables = [tab, np_tab, base]
    if topo_tab is not None:
        topo_tab.note = "\n".join(topo_notes)
        tables.append(topo_tab)
    else:
        base.note += "\n" + "\n".join(topo_notes)

    # Profile: numba-level stage timing.
    n_prof, rep_prof = (1_000, 3) if quick else (10_000, 5)
    pa, pb = perturbed_frames(pool, n_prof, seed=10_000)
    log("descriptor: stage profile")
    try:
        stages, total, facts = profile_describe(pa, pb, repeats=rep_prof)
    except Exception as exc:       # the staged copy no longer matches the library's loop
        tab.note += f"\nStage profile skipped: {exc}"
        return tables
    prof = Table(f"Descriptor profile: where describe's time goes ({n_prof:,} close-contact frames, "
                 f"{rep_prof} interleaved rounds)",
                 ["stage", "seconds", "us/frame", "share", "frames/s if alone"],
                 note="; ".join(f"{k}: {v}" if isinstance(v, str) else f"{k} {v:.3g}" for k, v in facts.items())
                 + ".\nMedians over the rounds: GLI matrix, bound, describe, and gather (the loop cut off after "
                   "it), of their times; each later stage, of each round's difference between the cut-offs "
                   "before and after it. A stage at or below zero (smaller than the noise between two cut-offs) "
                   "shows as 0 and is named under 'below the noise'; assembly is describe less the rest. "
                   "The frames/s of the throughput table above are the verdict; these are its split.")
    for name in STAGES:
        s = stages[name]
        prof.add(name, s, s / len(pa) * 1e6, f"{s / total:.0%}", len(pa) / s if s > 0 else None)
    prof.add("describe (total)", total, total / len(pa) * 1e6, "100%", len(pa) / total)
    res["profile"] = {"stages": stages, "total": total, "facts": facts}
    tables.append(prof)

    # What-ifs, measured (benchmarks/prototypes.py).
    from prototypes import subtangle_redundancy
    log("descriptor: what-ifs")
    red = subtangle_redundancy(pa[:50 if quick else 200], pb[:50 if quick else 200])
    what = Table("Descriptor what-ifs (benchmarks/prototypes.py), same frames",
                 ["change", "measured", "effect"])
    what.add("cache minimal subtangles per frame by (A sub-chain, B sub-chain)",
             f"{red['per_frame']:.0f} found per frame, {red['distinct_per_frame']:.0f} distinct "
             f"({red['frames']} frames)",
             f"the search repeats each one {red['redundancy']:.1f}x on average across path pairs")
    res["whatif"] = {"redundancy": red}
    tables.append(what)
    return tables
