"""Griffe extension: the docstrings' Sphinx roles as cross-references in the API reference.

The package's docstrings name objects the Sphinx way (:class:`~aerialmanip.model.RobotModel`,
:mod:`.registry`); Markdown would print the role.  Each becomes an optional autorefs
reference: a link where the target is documented in the site, plain code elsewhere.
Relative names resolve as Sphinx resolves them: from the docstring's module.
"""

from __future__ import annotations

import re

from griffe import Extension, Object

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


class SphinxRoles(Extension):
    def on_object(self, *, obj: Object, **kwargs) -> None:
        if obj.docstring is not None and ":" in obj.docstring.value:
            obj.docstring.value = ROLE.sub(lambda match: _reference(match, obj), obj.docstring.value)
