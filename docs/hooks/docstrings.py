"""A Griffe extension: the package's docstring conventions, read by mkdocstrings.

The docstrings follow Google style as Sphinx's napoleon reads it. mkdocstrings' parser
(Griffe) differs in three places, which this extension bridges when the docs are built;
the source stays as it is, and ``help()`` shows it unchanged.

- Cross-references are Sphinx roles (``:class:`FeedbackSpace```,
  ``:func:`~tips_gym.runs.teach```). Each becomes the Markdown cross-reference of
  mkdocs-autorefs, ``[`FeedbackSpace`][tips_gym.core.spaces.FeedbackSpace]``, with the
  name resolved in the scope of the documented object, as Python would resolve it.
  Names outside tips_gym (``json.dumps``, builtins) stay code without a link, and so
  do objects the reference leaves out (private, not in ``__all__``, or an attribute
  without documentation). A name that resolves to nothing is a warning, which fails
  ``mkdocs build --strict``; so is a link to an object no page shows (autorefs).
- Constants are documented by ``#:`` comments above them (Sphinx's attribute
  comments); they become the attributes' docstrings.
- The section title ``Example:`` (napoleon's singular) is read as ``Examples:``, so
  that the ``>>>`` lines under it render as code rather than as Markdown.
"""

from __future__ import annotations

import builtins
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(?P<target>[^`]+)`")
_EXAMPLE = re.compile(r"^(?P<indent>[ \t]*)Example:[ \t]*$", re.MULTILINE)
_PACKAGE = "tips_gym"
_logger = griffe.get_logger("tips_gym_docstrings")


def _comment_docstring(attr: griffe.Object) -> str | None:
    """The ``#:`` comment lines right above an attribute, as its docstring."""
    lines = attr.module.lines
    if not attr.lineno or not lines:
        return None
    found: list[str] = []
    index = attr.lineno - 2  # the line above, 0-based
    while index >= 0 and lines[index].lstrip().startswith("#:"):
        found.insert(0, lines[index].lstrip()[2:].strip())
        index -= 1
    return "\n".join(found) or None


def _lookup(pkg: griffe.Module, path: str) -> griffe.Object | griffe.Alias | None:
    """The object at a tips_gym path, or ``None`` where nothing is there."""
    try:
        return pkg if path == _PACKAGE else pkg[path.removeprefix(_PACKAGE + ".")]
    except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def _documented(found: griffe.Object | griffe.Alias) -> bool:
    """Whether the reference shows the object: public, and documented if an attribute."""
    try:
        target = found.final_target if found.is_alias else found
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return False
    if not found.is_public or any(not o.is_public for o in (target, *_parents(target))):
        return False
    return not target.is_attribute or target.docstring is not None


def _parents(obj: griffe.Object) -> list[griffe.Object]:
    out = []
    while obj.parent is not None:
        obj = obj.parent
        out.append(obj)
    return out


def _resolve(obj: griffe.Object, name: str) -> str | None:
    """The full path of ``name`` seen from ``obj``, or ``None`` where it does not resolve."""
    if name == _PACKAGE or name.startswith(_PACKAGE + "."):
        return name
    first, _, rest = name.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:  # the object's own members first (a class's methods)
        members = scope.all_members if scope.is_class else scope.members
        member = members.get(first)
        if member is not None:
            resolved = member.target_path if member.is_alias else member.path
            break
        scope = scope.parent
    else:
        try:
            resolved = obj.resolve(first)
        except griffe.NameResolutionError:
            return None
    return f"{resolved}.{rest}" if rest else resolved


def _rewrite(pkg: griffe.Module, obj: griffe.Object, text: str) -> str:
    def link(match: re.Match[str]) -> str:
        target = match["target"].strip()
        short = target.startswith("~")
        target = target.lstrip("~").lstrip(".")
        title = target.rsplit(".", 1)[-1] if short else target
        path = _resolve(obj, target)
        if path is None or not path.startswith(_PACKAGE):
            if path is None and "." not in target and not hasattr(builtins, target):
                _logger.warning(
                    "%s: the docstring names %r, which is not defined", obj.path, target
                )
            return f"`{title}`"
        found = _lookup(pkg, path)
        if found is None:
            _logger.warning("%s: the docstring names %s, which does not exist", obj.path, path)
            return f"`{title}`"
        if not _documented(found):
            return f"`{title}`"
        if found.is_alias:
            path = found.final_target.path
        return f"[`{title}`][{path}]"

    return _EXAMPLE.sub(r"\g<indent>Examples:", _ROLE.sub(link, text))


class DocstringDialect(griffe.Extension):
    """Rewrites every docstring of the package once it is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        """Visit every object of the package (aliases are the objects they point to)."""
        if pkg.name != _PACKAGE:
            return
        objects = list(_walk(pkg))
        for obj in objects:
            if obj.is_attribute and obj.docstring is None:
                comment = _comment_docstring(obj)
                if comment is not None:
                    obj.docstring = griffe.Docstring(comment, lineno=obj.lineno, parent=obj)
        for obj in objects:
            if obj.docstring is not None:
                obj.docstring.value = _rewrite(pkg, obj, obj.docstring.value)


def _walk(obj: griffe.Object) -> list[griffe.Object]:
    """The object and every member defined under it (not the names it imports)."""
    out = [obj]
    for member in obj.members.values():
        if not member.is_alias:
            out.extend(_walk(member))
    return out
