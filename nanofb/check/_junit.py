"""JUnit XML for CI systems: one ``<testcase>`` per condition.

Every text that goes into the document (the design name in the suite name and classname, the
messages and descriptions) passes :func:`xml_text`: characters XML 1.0 does not allow (ESC,
BEL and the other C0 controls except tab and newlines, lone surrogates, U+FFFE/U+FFFF) are
written as visible ``\\xNN`` / ``\\uNNNN`` escapes, so the document stays well-formed.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

from ..html import ConditionTable

__all__ = ["junit_xml", "xml_text"]

_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def xml_text(text: str) -> str:
    """``text`` with every character XML 1.0 does not allow written as a visible escape."""
    return _NOT_XML.sub(lambda m: repr(m.group())[1:-1], text)


def junit_xml(result: ConditionTable, *, command: str = "check") -> str:
    """Render ``result`` as a JUnit XML document (a single ``<testsuite>``).

    Parameters
    ----------
    result : CheckResult or ConditionTable
    command : str, optional
        The command that produced it (``"check"`` or ``"validate"``): the suite is named
        ``nanofb <command> <design>``. The ``classname`` is ``nanofb.<command>.<design>`` with the
        dots of the design name replaced by ``_`` (CI viewers split a classname at dots).

    Returns
    -------
    str
        XML text; failed conditions carry a ``<failure>`` with both sides and the ratio.
    """
    failures = sum(not c.passed for c in result.conditions)
    suite = ET.Element(
        "testsuite",
        name=xml_text(f"nanofb {command} {result.design}"),
        tests=str(len(result.conditions)),
        failures=str(failures),
        errors="0",
        skipped="0",
    )
    classname = xml_text(f"nanofb.{command}.{result.design.replace('.', '_')}")
    for c in result.conditions:
        case = ET.SubElement(suite, "testcase", classname=classname, name=c.name)
        lhs, rhs, unit = c.shown
        text = (f"{c.name}: lhs {lhs:.6g} {c.relation} rhs {rhs:.6g} [{unit}], ratio {c.ratio:.6g} "
                f"(margin {result.margin:g}); source: {c.citation}")
        if not c.passed:
            fail = ET.SubElement(case, "failure", message=xml_text(text), type="ConditionFailed")
            fail.text = xml_text(c.description)
        else:
            out = ET.SubElement(case, "system-out")
            out.text = xml_text(text)
    ET.indent(suite)
    return ET.tostring(suite, encoding="unicode", xml_declaration=True) + "\n"
