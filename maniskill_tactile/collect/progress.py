"""Progress bars (overall + one per object in flight) fed by events from the workers."""

from __future__ import annotations

from tqdm.auto import tqdm


class Progress:
    """Consumes ``(event, object_id, ...)`` tuples from :class:`~.runner.ObjectWorker` (in-process or via a queue)."""

    def __init__(self, objects: list[str], settings, enabled: bool = True, collect: bool = True):
        self.enabled, self.s = enabled, settings
        self.per_object: dict[str, tqdm] = {}
        off = not enabled
        sel_total = len(objects) * len(settings.scales) * settings.selection_attempts
        self.sel = tqdm(total=sel_total, desc="selection attempts", unit="att", disable=off or not settings.selection
                        or settings.scales_file is not None, position=0)  # fmt: skip
        self.col = tqdm(total=len(objects) * settings.valid_per_object, desc="valid samples", unit="smp",
                        disable=off or not collect, position=1)  # fmt: skip
        self.attempts = {o: 0 for o in objects}

    def _bar(self, obj: str, desc: str, total: int) -> tqdm:
        old = self.per_object.pop(obj, None)
        if old is not None:
            old.close()
        bar = tqdm(total=total, desc=f"{obj[:28]:<28} {desc}", leave=False, disable=not self.enabled)
        self.per_object[obj] = bar
        return bar

    def handle(self, event: str, obj: str, *data) -> None:
        if event == "sel_start":
            self._bar(obj, "select", data[0])
        elif event == "sel":
            self.sel.update(data[0])
            self.per_object[obj].update(data[0])
        elif event == "sel_extra":
            self.sel.total += data[0]
            self.sel.refresh()
            self.per_object[obj].total += data[0]
        elif event == "col_start":
            self._bar(obj, "collect", data[0])
        elif event == "col":
            self.attempts[obj] += data[0]
            bar = self.per_object[obj]
            step = min(data[1], max(0, bar.total - bar.n))  # valid beyond the target are not progress
            self.col.update(step)
            bar.update(step)
            bar.set_postfix(attempts=self.attempts[obj], refresh=False)
        elif event == "done":
            summary = data[0]
            # objects dropped by selection or stopped by the attempt cap never reach the target
            short = self.s.valid_per_object - min(summary["valid"], self.s.valid_per_object)
            self.col.total -= short
            self.col.refresh()
            bar = self.per_object.pop(obj, None)
            if bar is not None:
                bar.close()

    def close(self) -> None:
        for bar in self.per_object.values():
            bar.close()
        self.sel.close()
        self.col.close()
