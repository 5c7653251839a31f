"""``nanofb check``: every inequality of the paper and nanofb's own, with margins.

Both sides of each continuous condition are derived in :mod:`nanofb.symbolic`, the sampled
loop's maps in :mod:`nanofb.estimators`; this package holds the table of conditions, their pass
rule, the result objects and :func:`check_design`, the one function that judges a design.
See ``docs/conditions.md`` for the derivation of each condition.
"""

from ..html import check_table_html as check_table_html  # rendered in nanofb.html; kept here for callers
from ..html import result_html as result_html
from ._check import DEFAULT_DURATION as DEFAULT_DURATION
from ._check import FEEDFORWARD_CONDITIONS as FEEDFORWARD_CONDITIONS
from ._check import WINDOW_CONDITIONS as WINDOW_CONDITIONS
from ._check import assert_design_ok as assert_design_ok
from ._check import check_design as check_design
from ._check import default_travel as default_travel
from ._conditions import CONDITIONS as CONDITIONS
from ._conditions import condition_names as condition_names
from ._margins import LoopMargins as LoopMargins
from ._margins import loop_margins as loop_margins
from ._margins import margin_conditions as margin_conditions
from ._margins import sampled_margins as sampled_margins
from ._result import CheckResult as CheckResult
from ._result import Condition as Condition
from ._rule import RELATIONS as RELATIONS
from ._rule import margin_decades as margin_decades
from ._rule import passes as passes
from ._sampled import MAX_WINDOW_TAPS as MAX_WINDOW_TAPS
from ._sampled import N_SAMPLED_PHASES as N_SAMPLED_PHASES
from ._sampled import sampled_conditions as sampled_conditions
from ._sampled import sampled_cost_note as sampled_cost_note
from ._sources import PAPER_NUMBERS as PAPER_NUMBERS
from ._sources import cite as cite
