"""The fixed C text of an export: template files shipped in ``qsynth/codegen/templates/``.

A template is C text with ``${key}`` placeholders (:class:`string.Template`; C itself has no
``$``). :func:`render` fills every placeholder of a template in one pass, so nothing inside a
value is read as a placeholder, and refuses a set of values that is not exactly the template's
placeholders. The values are text their callers have made safe for where it stands: a checked C
identifier (:func:`qsynth.codegen.c_source.check_name`), a number written from a float, a C type
name, or comment lines passed through :func:`qsynth.codegen.header_comment.comment_safe`.

Templates::

    api.h.in          the API header of one variant (types, sizes, layout, prototypes)
    api.c.in          the thin wrapper over the CasADi step (default coefficients, init, step)
    test_driver.c.in  the test driver (reads the vectors, runs the step, prints the errors)
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from string import Template

from qsynth.core.errors import ExportError

__all__ = ["render", "template_text"]


@lru_cache(maxsize=None)
def template_text(name: str) -> str:
    """The text of the template file ``name`` of ``qsynth/codegen/templates/``."""
    try:
        return (resources.files("qsynth.codegen") / "templates" / name).read_text(encoding="utf-8")
    except OSError as exc:
        raise ExportError(f"cannot read the C template {name!r} of the qsynth installation: "
                          f"{exc.strerror or exc}") from exc


def render(template: str, /, **values: str) -> str:
    """The template file ``template`` with each ``${key}`` replaced by ``values[key]`` (text, inserted as is).

    Raises
    ------
    ExportError
        A value that is not a string, or keys that are not exactly the template's placeholders.
    """
    t = Template(template_text(template))
    bad = sorted(k for k, v in values.items() if not isinstance(v, str))
    if bad:
        raise ExportError(f"the C template {template!r} takes text only, got {', '.join(bad)} of other types")
    wanted, given = set(t.get_identifiers()), set(values)
    if not t.is_valid() or wanted != given:
        raise ExportError(f"the C template {template!r} has the placeholders {sorted(wanted)}, given {sorted(given)}")
    return t.substitute(values)
