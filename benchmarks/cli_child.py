"""Child process of the build and query benchmarks: the real ``tangleidx`` CLI, measured.

Usage: ``python benchmarks/cli_child.py REPORT.json COMMAND ARGS...`` (the CLI's own arguments).

In: a JSON path for the report, then the arguments of ``tangleidx``. Out: the CLI's output and
exit status, unchanged; in REPORT.json this process's peak RSS (``VmHWM`` of
/proc/self/status, read at exit: unlike ``ru_maxrss`` it does not inherit the parent's peak
across fork and exec) and, for ``build``, the BuildReport (timings per stage, frames,
seconds). The only difference from running ``tangleidx ...`` is that
``tangleidx.build.build_index`` is wrapped to keep its report (the command imports it at call
time, so the wrapper is what runs).
"""

import atexit
import json
import sys
import time

T0 = time.perf_counter()


def peak_rss_mb() -> float:
    """This process's peak resident set size (VmHWM), MB; NaN where /proc is absent."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def main() -> None:
    report_path, args = sys.argv[1], sys.argv[2:]
    record: dict = {}

    def save() -> None:
        record["vmhwm_mb"] = peak_rss_mb()
        record["process_seconds"] = time.perf_counter() - T0
        with open(report_path, "w") as fh:
            json.dump(record, fh)

    atexit.register(save)
    import tangleidx.build as build

    original = build.build_index

    def recorded(*a, **k):
        t0 = time.perf_counter()
        report = original(*a, **k)
        record.update({"timings": report.timings, "seconds": report.seconds, "frames": report.frames,
                       "frames_indexed": report.frames_indexed, "indexed": report.indexed,
                       "clips": report.clips, "build_index_seconds": time.perf_counter() - t0,
                       "process_start_to_build": t0 - T0})
        return report

    build.build_index = recorded
    from tangleidx_cli.main import run as cli

    cli(args, prog_name="tangleidx")


if __name__ == "__main__":
    main()
