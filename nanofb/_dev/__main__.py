"""``python -m nanofb._dev screenshot|browser-screenshot|readme-table``: README images and key table.

``readme-table [--write | --check] [--readme README.md]`` prints the README's design-key table
generated from :mod:`nanofb._schema`, writes it between the README's markers, or checks it.

``browser-screenshot`` (the README's ``docs/img/tuning.png``) renders the tuning notebook in
JupyterLab in headless Chromium, moves the ``k_x`` slider as a user would and photographs the tuner;
``screenshot`` saves the notebook's static snapshot figure instead.
"""

from __future__ import annotations

import argparse
import sys

from .._schema import readme_table
from .browser import LabSession
from .notebooks import save_screenshot
from .readme import readme_table_block, write_table


def main(argv: list[str] | None = None) -> int:
    """Execute ``notebooks/01_gain_tuning.ipynb`` and save its snapshot figure; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m nanofb._dev")
    sub = parser.add_subparsers(dest="command", required=True)
    shot = sub.add_parser("screenshot", help="render docs/img/tuning.png from the notebook's figure output")
    shot.add_argument("--out", default="docs/img/tuning.png")
    shot.add_argument("--notebook", default=None)
    shot.add_argument("--quick", action="store_true", help="execute with NANOFB_NOTEBOOK_QUICK=1")
    web = sub.add_parser("browser-screenshot", help="docs/img/tuning.png, JupyterLab in Chromium")
    web.add_argument("--out", default="docs/img/tuning.png")
    web.add_argument("--notebook", default="notebooks/01_gain_tuning.ipynb")
    web.add_argument("--quick", action="store_true", help="execute with NANOFB_NOTEBOOK_QUICK=1")
    web.add_argument("--k-x", type=float, default=120.0, help="k_x [N/m] typed into the slider (default 120)")
    table = sub.add_parser("readme-table", help="the README's design-key table, from nanofb._schema")
    table.add_argument("--readme", default="README.md")
    mode = table.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="put it between the README's markers")
    mode.add_argument("--check", action="store_true", help="exit 1 when the README's table is stale")
    args = parser.parse_args(argv)
    if args.command == "readme-table":
        if args.write:
            print(f"{args.readme}: {'updated' if write_table(args.readme) else 'already up to date'}")
            return 0
        if args.check:
            with open(args.readme, encoding="utf-8") as fh:
                fresh = readme_table_block(fh.read()) == readme_table()
            print(f"{args.readme}: design-key table {'up to date' if fresh else 'stale'}")
            return 0 if fresh else 1
        sys.stdout.write(readme_table())
        return 0
    if args.command == "browser-screenshot":
        with LabSession(args.notebook, quick=args.quick, timeout=300) as lab:
            lab.open_and_run_all()
            before = lab.check_row("kI_nominal")
            lab.set_slider("k_x", args.k_x)
            lab.wait("the table to follow the slider", lambda: lab.check_row("kI_nominal") != before)
            lab.wait("the figures to be redrawn", lambda: lab.js(
                "return !document.querySelector('.nanofb-error')"))
            path = lab.screenshot(args.out)
        print(f"wrote {path}")
        return 0
    path = save_screenshot(args.out, notebook=args.notebook, quick=args.quick)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
