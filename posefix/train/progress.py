"""A rich progress bar with the running loss, or nothing when disabled (other ranks, tests)."""

from __future__ import annotations


class TrainingProgress:
    def __init__(self, total: int, done: int = 0, enabled: bool = True, unit: str = "", label: str = "training",
                 quantity: str = "loss"):
        self.progress = None
        if enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.progress = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(),
                                     TextColumn(quantity + " {task.fields[loss]:.4g}" + unit), TimeRemainingColumn())
            self.progress.start()
            self.task = self.progress.add_task("train", total=total, completed=done, loss=float("nan"))

    def update(self, advance: int, loss: float) -> None:
        if self.progress:
            self.progress.update(self.task, advance=advance, loss=loss)

    def close(self) -> None:
        if self.progress:
            self.progress.stop()
