"""The one progress-bar helper of the command line (tqdm on stderr; the library itself is quiet)."""
import sys

__all__ = ["progress_bar"]


def progress_bar(quiet, *, unit="light", frames=None):
    """``(progress, close)`` for a library ``progress(stage, done, total)`` callback.

    Each stage gets its own transient tqdm bar on stderr, counted in ``unit``; a stage whose
    count restarts (the next frame of an animation) resets its bar.  ``frames`` (a count) adds a
    permanent outer bar, stage ``"frames"``.  ``quiet`` gives ``(None, a no-op)``.
    """
    if quiet:
        return None, lambda: None
    from tqdm import tqdm  # imported when a bar is drawn: the CLI starts faster without it

    bars = {}
    if frames is not None:
        bars["frames"] = tqdm(total=frames, desc="frames", unit="frame", file=sys.stderr)

    def progress(stage, done, total):
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = tqdm(total=total, desc=stage, unit=unit, file=sys.stderr, leave=False)
        if done < bar.n:  # a new frame starts the stage again
            bar.reset(total=total)
        bar.update(done - bar.n)

    def close():
        for bar in reversed(list(bars.values())):
            bar.close()

    return progress, close
