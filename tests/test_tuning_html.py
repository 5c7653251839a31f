"""The check table as HTML: one coloured row per condition, escaped text."""

import math
from html.parser import HTMLParser

import pint

from nanofb import PRESETS
from nanofb.check import CheckResult, Condition, check_design
from nanofb.tuning import FAIL_COLOR, PASS_COLOR, check_table_html, error_html


class _Rows(HTMLParser):
    """Collect ``<tr>`` attributes and cell texts of the table body."""

    def __init__(self):
        super().__init__()
        self.rows, self.caption, self._cells, self._in = [], "", None, None

    def handle_starttag(self, tag, attrs):
        if tag == "tr" and "class" in dict(attrs):
            self.rows.append({"attrs": dict(attrs), "cells": []})
            self._cells = self.rows[-1]["cells"]
        elif tag == "td" and self._cells is not None:
            self._cells.append("")
            self._in = "td"
        elif tag == "caption":
            self._in = "caption"

    def handle_endtag(self, tag):
        if tag in ("td", "caption"):
            self._in = None
        if tag == "tr":
            self._cells = None

    def handle_data(self, data):
        if self._in == "td":
            self._cells[-1] += data
        elif self._in == "caption":
            self.caption += data


def _parse(text):
    p = _Rows()
    p.feed(text)
    return p


UREG = pint.UnitRegistry()


def test_rows_match_the_check_result_of_the_paper_design():
    res = check_design(PRESETS["paper-uncertain"])
    p = _parse(check_table_html(res))
    assert [r["attrs"]["data-condition"] for r in p.rows] == list(res.names())
    for row, cond in zip(p.rows, res.conditions, strict=True):
        assert row["attrs"]["class"] == ("pass" if cond.passed else "fail")
        assert (PASS_COLOR if cond.passed else FAIL_COLOR) in row["attrs"]["style"]
        name, lhs, rhs, unit, ratio, need, verdict, gains, source = row["cells"]
        assert name == cond.name and source.startswith(cond.source)
        assert unit in ("nm", "nN", "nN**2*s", "N/m", "N/(m*s)", "1/s", "1")  # the design file's units
        factor = UREG.Quantity(1.0, cond.unit).to(unit).magnitude  # SI -> shown, by pint
        assert verdict == ("pass" if cond.passed else "FAIL")
        for text, value in ((lhs, cond.lhs * factor), (rhs, cond.rhs * factor), (ratio, cond.ratio)):
            if math.isfinite(value):
                assert math.isclose(float(text), value, rel_tol=5e-3)
        assert need == ("<= 0.1" if cond.relation == "<<" else "< 1")
        assert gains == ("yes" if cond.gain_dependent else "no (plant)")
    n_fail = len(res.failed)
    assert f"{n_fail} of {len(res.conditions)} conditions FAIL" in p.caption


def _cond(name, passed, **kw):
    base = dict(lhs=1.0, rhs=2.0, unit="N/m", ratio=0.5, source="src", relation="<",
                gain_dependent=True, description="d")
    base.update(kw)
    return Condition(name=name, passed=passed, **base)


def test_text_is_escaped_and_special_numbers_shown():
    res = CheckResult(
        design="<b>x</b>",
        conditions=(
            _cond("a<script>", True, description='say "hi" & <go>'),
            _cond("b", False, lhs=math.inf, ratio=math.nan, relation="<<"),
        ),
        margin=10.0,
        travel=6e-8,
    )
    text = check_table_html(res)
    assert "<script>" not in text and "<b>x</b>" not in text
    assert "a&lt;script&gt;" in text and "&quot;hi&quot; &amp; &lt;go&gt;" in text
    p = _parse(text)
    assert [r["attrs"]["class"] for r in p.rows] == ["pass", "fail"]
    assert p.rows[1]["cells"][1] == "inf" and p.rows[1]["cells"][4] == "nan"
    assert "1 of 2 conditions FAIL" in p.caption


def test_all_pass_caption_and_custom_title():
    res = CheckResult("d", (_cond("a", True),), 10.0, 0.0)
    assert "all conditions pass" in _parse(check_table_html(res)).caption
    assert _parse(check_table_html(res, title="T & C")).caption == "T & C"


def test_error_html_escapes():
    text = error_html("controller.T: must be > 0, got <0>")
    assert "&lt;0&gt;" in text and "nanofb-error" in text
