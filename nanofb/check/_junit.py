"""JUnit XML for CI systems: one ``<testcase>`` per condition."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ..html import ConditionTable

__all__ = ["junit_xml"]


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
        name=f"nanofb {command} {result.design}",
        tests=str(len(result.conditions)),
        failures=str(failures),
        errors="0",
        skipped="0",
    )
    classname = f"nanofb.{command}.{result.design.replace('.', '_')}"
    for c in result.conditions:
        case = ET.SubElement(suite, "testcase", classname=classname, name=c.name)
        lhs, rhs, unit = c.shown
        text = (f"{c.name}: lhs {lhs:.6g} {c.relation} rhs {rhs:.6g} [{unit}], ratio {c.ratio:.6g} "
                f"(margin {result.margin:g}); source: {c.citation}")
        if not c.passed:
            fail = ET.SubElement(case, "failure", message=text, type="ConditionFailed")
            fail.text = c.description
        else:
            out = ET.SubElement(case, "system-out")
            out.text = text
    ET.indent(suite)
    return ET.tostring(suite, encoding="unicode", xml_declaration=True) + "\n"
