"""Time from Ctrl-C (SIGINT) to the exit of a linbtf verb: ``python benchmarks/interrupt.py SECONDS VERB ...``.

Starts ``python -m linbtf.cli VERB ...`` in the current folder, sends SIGINT after SECONDS, and prints the
exit status, the seconds from the signal to the exit and the tail of stderr. BENCHMARKS.md ("Ctrl-C during a
long native call") used ``python benchmarks/interrupt.py 15 synth wood --size 32 -o x.btf -q``.
"""

import signal
import subprocess
import sys
import time


def main() -> None:
    wait, argv = float(sys.argv[1]), sys.argv[2:]
    p = subprocess.Popen([sys.executable, "-m", "linbtf.cli", *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(wait)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate()
    print(f"status {p.returncode}, exit {time.perf_counter() - t0:.3f} s after SIGINT")
    print("stderr:", err[-300:].strip())


if __name__ == "__main__":
    main()
