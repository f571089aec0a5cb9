"""The one progress-bar helper of the command line (tqdm on stderr; the library itself is quiet),
and the one-line note printed before a run that must first compile the Numba kernels."""
import os
import sys
import time

import numba

__all__ = ["progress_bar", "cold_kernels", "compile_note", "COMPILE_SECONDS"]
#: seconds the first render spends compiling them: 19 s measured on an idle 2-core machine
#: (issue 14); 77 s on a 2-core machine at load average 7.3
COMPILE_SECONDS = 20


def _kernel_modules():
    """Every loaded ``hybridocc...._kernels`` module (the command line has imported them all,
    through the stages; looked up, not imported, so the kernels stay private to their stage)."""
    return [m for n, m in sorted(sys.modules.items()) if n.startswith("hybridocc.") and n.endswith("_kernels")]


def cold_kernels(modules=None):
    """``(cold, total)``: names of the cached kernels in ``modules`` (default: every loaded
    kernel module) whose Numba cache index file
    (``*.nbi``, in ``__pycache__`` or ``NUMBA_CACHE_DIR``) does not exist yet (they compile on
    first use), and how many cached kernels there are."""
    cold, total = [], 0
    for module in _kernel_modules() if modules is None else modules:
        for name, value in sorted(vars(module).items()):
            if isinstance(value, numba.core.registry.CPUDispatcher) and value.__module__ == module.__name__:
                try:
                    index = value._cache._cache_file._index_path  # Numba's own locator of the index file
                except AttributeError:  # an uncached kernel, or another Numba's layout: no note
                    continue
                total += 1
                if not os.path.exists(index):
                    cold.append(f"{module.__name__}.{name}")
    return cold, total


def compile_note(quiet):
    """Print ``hybridocc: compiling kernels (once, about N s)`` on stderr when the cache is cold --
    more than half of the kernels have no index file (a render never uses a few of them, so a
    warm cache still lacks those) -- and not ``quiet``; returns whether it did."""
    if quiet:
        return False
    cold, total = cold_kernels()
    if 2 * len(cold) <= total:
        return False
    print(f"hybridocc: compiling kernels (once, about {COMPILE_SECONDS} s; later runs reuse the cache)",
          file=sys.stderr, flush=True)
    return True


def progress_bar(quiet, *, unit="light", frames=None, stream=None):
    """``(progress, close)`` for a library ``progress(stage, done, total)`` callback.

    On a terminal each stage gets its own transient tqdm bar on stderr, counted in ``unit``; a
    stage whose count restarts (the next frame of an animation) resets its bar; ``frames`` (a
    count) adds a permanent outer bar, stage ``"frames"``.  When stderr is not a terminal (a log
    file, a pipe) no bar and no escape code is written: each stage prints one plain line when it
    completes (``hybridocc: STAGE: DONE/TOTAL UNIT (S s)``), so the result message that follows
    starts a line of its own.  ``quiet`` gives ``(None, a no-op)``.
    """
    if quiet:
        return None, lambda: None
    stream = sys.stderr if stream is None else stream
    if not stream.isatty():
        return _plain_lines(stream, unit)
    from tqdm import tqdm  # imported when a bar is drawn: the CLI starts faster without it

    bars = {}
    if frames is not None:
        bars["frames"] = tqdm(total=frames, desc="frames", unit="frame", file=stream)

    def progress(stage, done, total):
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = tqdm(total=total, desc=stage, unit=unit, file=stream, leave=False)
        if done < bar.n:  # a new frame starts the stage again
            bar.reset(total=total)
        bar.update(done - bar.n)

    def close():
        for bar in reversed(list(bars.values())):
            bar.close()

    return progress, close


def _plain_lines(stream, unit):
    started = {}

    def progress(stage, done, total):
        clock = started.setdefault(stage, time.perf_counter())
        if done >= total:
            what = "frame" if stage == "frames" else unit
            print(f"hybridocc: {stage}: {done}/{total} {what}{'s' if total != 1 else ''} "
                  f"({time.perf_counter() - clock:.1f} s)", file=stream, flush=True)
            started.pop(stage, None)

    return progress, lambda: None
