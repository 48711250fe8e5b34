"""Griffe extension: the package's plain-text docstrings read as Markdown in the API reference.

- Roles: the docstrings name objects the Sphinx way (:class:`~aerialmanip.model.RobotModel`,
  :mod:`.registry`), which Markdown would print.  Each becomes an optional autorefs
  reference: a link where the target is documented in the site, plain code elsewhere.
  Relative names resolve as Sphinx resolves them: from the docstring's module.
- Field lines (``q : (nq,) ...``, ``tau (nv,): ...``, ``reset(t, state): ...``) start a
  new line instead of running on in the paragraph Markdown would join them into.
- A paragraph ending in ``::`` (reST's literal block) ends in ``:``; the indented block
  after it is already a Markdown code block.
"""

from __future__ import annotations

import re

from griffe import Extension, Object

NAME = r"`{0,2}[A-Za-z_][\w.]*`{0,2}"
FIELD = re.compile(rf"^{NAME}(?:, ?{NAME})*(?: ?\([^)]*\))?`{{0,2}} ?:(?!:)(?:\s|$)")
LITERAL_BLOCK = re.compile(r"::$", re.MULTILINE)
ROLE = re.compile(r":(?:py:)?(?:mod|class|func|meth|attr|data|exc|obj|const):`(?P<tilde>~?)(?P<name>[\w.]+)(?:\(\))?`")


def _identifier(name: str, obj: Object) -> str:
    module = obj.module
    if name.startswith("."):  # relative to the module's package
        package = module.path if module.is_package else module.parent.path
        return package + name
    if name.split(".")[0] == module.package.name:
        return name
    return f"{module.path}.{name}"  # a name in the docstring's own module


def _reference(match: re.Match, obj: Object) -> str:
    name = match["name"]
    title = name.rsplit(".", 1)[-1] if match["tilde"] else name.lstrip(".")
    return f'<autoref identifier="{_identifier(name, obj)}" optional><code>{title}</code></autoref>'


def _break_before_fields(text: str) -> str:
    lines = text.split("\n")
    for i in range(1, len(lines)):
        prose = lines[i - 1].strip() and not lines[i - 1].startswith(" ")
        if prose and FIELD.match(lines[i]):
            lines[i - 1] += "<br>"
    return "\n".join(lines)


class PlainTextDocstrings(Extension):
    def on_object(self, *, obj: Object, **kwargs) -> None:
        if obj.docstring is None or ":" not in obj.docstring.value:
            return
        text = ROLE.sub(lambda match: _reference(match, obj), obj.docstring.value)
        obj.docstring.value = _break_before_fields(LITERAL_BLOCK.sub(":", text))
