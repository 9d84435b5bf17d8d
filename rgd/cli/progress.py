"""The iteration progress bar the training commands share: a rich bar whose description is a
headline of the latest logged numbers."""

from __future__ import annotations

from collections.abc import Callable


def num(row: dict, key: str, fmt: str = ".2f") -> str:
    """``row[key]`` formatted, or "n/a" when it was not logged."""
    v = row.get(key)
    return "n/a" if v is None else format(v, fmt)


class IterationBar:
    """``with IterationBar("teacher", headline) as bar: bar(it, total, row)``. With ``merge``
    the headline sees every number logged so far (rows that log only some keys keep the
    others on screen)."""

    def __init__(self, label: str, headline: Callable[[dict], str], merge: bool = False):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        self.bar = Progress(
            f"[bold]{label}", BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
            "{task.description}",
        )  # fmt: skip
        self.headline, self.merge = headline, merge
        self.task = None
        self.last: dict = {}

    def __call__(self, it: int, total: int, row: dict) -> None:
        if self.task is None:
            self.task = self.bar.add_task("", total=total)
        if self.merge:
            self.last.update({k: v for k, v in row.items() if v is not None})
            row = self.last
        self.bar.update(self.task, completed=it, total=total, description=self.headline(row))

    def __enter__(self) -> IterationBar:
        self.bar.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bar.stop()
