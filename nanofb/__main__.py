import signal
import sys

from .cli import main

code = main()
signal.signal(signal.SIGINT, signal.SIG_IGN)  # the work is done: a Ctrl-C during shutdown changes nothing
sys.exit(code)
