"""The check table as HTML for the tuner (the renderer lives in :mod:`nanofb.html`, a low layer)."""

from ..html import FAIL_COLOR as FAIL_COLOR
from ..html import PASS_COLOR as PASS_COLOR
from ..html import check_table_html as check_table_html
from ..html import error_html as error_html

__all__ = ["PASS_COLOR", "FAIL_COLOR", "check_table_html", "error_html"]
