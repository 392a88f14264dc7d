"""Exceptions raised at the Python boundary (kernels only set status codes), and the
"did you mean" hint of their messages."""
import difflib


class NonschwError(ValueError):
    """Bad input or an impossible request; the message is one line naming the bad value."""


class ForbiddenOrbitError(NonschwError):
    """A single orbit was asked for whose initial condition is outside the allowed region."""


class DeformationError(NonschwError):
    """The deformation makes 1 + h(r) vanish (or turn negative) outside the horizon."""


def did_you_mean(value, choices) -> str:
    """' (did you mean 'X'?)' with the choice nearest to ``value`` (a case-insensitive match
    first, so 'q' suggests 'Q'), or '' when there are no choices."""
    choices = [str(c) for c in choices]
    if not choices:
        return ""
    text = str(value)
    same_case = [c for c in choices if c.lower() == text.lower()]
    if same_case:
        return f" (did you mean {same_case[0]!r}?)"
    lowered = {c.lower(): c for c in choices}
    near = difflib.get_close_matches(text.lower(), list(lowered), n=1, cutoff=0.0)
    return f" (did you mean {lowered[near[0]]!r}?)" if near else ""


def install_hint(extra: str) -> str:
    """How to install the optional ``extra`` from wherever the user stands: its packages as the
    installed package's metadata lists them (an index has those, not this package), and the
    extra itself for a checkout."""
    import importlib.metadata
    import re

    try:
        wanted = [r.split(";")[0].strip() for r in importlib.metadata.requires("nonschw-ti") or ()
                  if re.search(rf"extra\s*==\s*['\"]{re.escape(extra)}['\"]", r)]
    except importlib.metadata.PackageNotFoundError:  # (run from a checkout that was never installed)
        wanted = []
    packages = " ".join(f"'{w}'" if any(c in w for c in "<>=[") else w for w in wanted)
    return (f"pip install {packages} (the '{extra}' extra; in a checkout of nonschw-ti: pip install '.[{extra}]')"
            if packages else f"in a checkout of nonschw-ti: pip install '.[{extra}]'")
