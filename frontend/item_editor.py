"""The Build tab's editor of one kind of item (its contacts or its joints): the *Selected contact* and
*Joints* folders' dropdown of names, the selected item's fields and its Delete button
(:class:`ItemEditor`; the panel is :mod:`grasp_explorer.frontend.panels.build`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Optional

import viser

if TYPE_CHECKING:  # the panel's context, for the annotations only
    from .panels.base import Quiet, TabContext

NONE = "(none)"
#: A disabled dropdown's only option (nothing selected: the fields show no stale item).
BLANK = "—"


class ItemEditor:
    """The selected contact or joint (``kind`` "contacts" or "joints"): its dropdown, its fields and its
    Delete button.  A changed field is one undoable edit; with nothing selected the fields are blank and
    disabled.  ``fields`` maps a field key to ``(widget, read, write, blank)``: ``read(item)`` gives the
    widget's value for an item, ``write(name, value)`` makes the edit, ``blank`` is the value shown when
    nothing is selected."""

    def __init__(self, ctx: TabContext, quiet: Quiet, kind: str, pick: viser.GuiDropdownHandle,
                 fields: dict[str, tuple], delete_button: viser.GuiButtonHandle,
                 delete: Callable[[str], bool], on_select: Callable[[], None]) -> None:
        self.ctx, self.quiet, self.kind = ctx, quiet, kind
        self.pick, self.fields = pick, fields
        self.delete_button = delete_button
        self.delete, self.on_select = delete, on_select
        self.selected: Optional[str] = None
        self.options: dict[str, list[str]] = {}  # a dropdown field's options while enabled
        #: Fields that apply only to some items (a hard finger has no torsion): key -> predicate(item).
        self.applies: dict[str, Callable[[dict], bool]] = {}
        pick.on_update(ctx.guarded(lambda _: self.select()))
        for key, (widget, *_rest) in fields.items():
            widget.on_update(ctx.guarded(lambda _, key=key: self.field_changed(key)))
        delete_button.on_click(ctx.guarded(lambda _: self.delete_selected()))

    def item(self) -> Optional[dict]:
        """The selected item in the current model (None: none selected, or gone)."""
        return self.ctx.session.item(self.kind, self.selected)

    def select(self, name: Optional[str] = None) -> None:
        """Select ``name`` (default: what the dropdown shows) and show its fields."""
        if self.quiet.on and name is None:
            return
        if name is not None:
            with self.quiet():
                self.pick.value = name
        value = self.pick.value
        self.selected = None if value == NONE else value
        self.sync()
        self.on_select()

    def set_options(self, key: str, options: list[str]) -> None:
        self.options[key] = list(options)

    def sync(self) -> None:
        """The fields show the selected item, or are blank and disabled."""
        item = self.item()
        if item is None:
            self.selected = None
        with self.quiet():
            if item is None and self.pick.value != NONE:
                self.pick.value = NONE
            for key, (widget, read, _write, blank) in self.fields.items():
                is_dropdown = isinstance(widget, viser.GuiDropdownHandle)
                if item is None:
                    if is_dropdown:
                        widget.options = [BLANK]
                    widget.value = blank
                    widget.disabled = True
                    continue
                value = read(item)
                if is_dropdown:
                    options = list(self.options.get(key, []))
                    if value not in options:
                        options.append(value)
                    if list(widget.options) != options:
                        widget.options = options
                widget.value = value
                widget.disabled = not self.applies.get(key, lambda _item: True)(item)
            self.delete_button.disabled = item is None

    def set_names(self, names: list[str]) -> None:
        """The model's items (after an edit): a selection that is gone is dropped."""
        options = [NONE] + names
        with self.quiet():
            self.pick.options = options
            if self.selected not in options:
                self.selected = None
                self.pick.value = NONE

    def field_changed(self, key: str) -> None:
        if self.quiet.on or self.selected is None:
            return
        current = self.item()
        widget, read, write, _blank = self.fields[key]
        value = widget.value
        if current is None or value == BLANK or read(current) == value:
            return
        name = self.selected
        if key == "name":  # the selection follows the new name
            new = str(value).strip()

            def rename() -> bool:
                ok = write(name, new)
                if ok:
                    self.selected = new
                return ok
            self.ctx.do(rename)
            return
        self.ctx.do(lambda: write(name, value))

    def delete_selected(self) -> None:
        if self.selected is not None:
            name, self.selected = self.selected, None
            self.ctx.do(lambda: self.delete(name))
