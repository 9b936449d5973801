"""Ctrl-C (SIGINT, a notebook's "interrupt kernel") stops a long call (a trial, a two-year MPC
run) promptly with KeyboardInterrupt: no panic, no waiting for the run to end."""

import signal
import subprocess
import sys
import textwrap
import time

# A call (a trial of about a minute on two cores by default); it prints READY just before.
SCRIPT = textwrap.dedent(
    """
    import sys, time
    import hpa
    print("READY", flush=True)
    start = time.perf_counter()
    try:
        {call}
    except KeyboardInterrupt:
        print(f"INTERRUPTED after {{time.perf_counter() - start:.2f}} s", flush=True)
        sys.exit(7)
    print("FINISHED", flush=True)
    """
)


def run_and_interrupt(policies, call=None, after_s=1.5):
    call = call or f'hpa.trial("primary-hc", patients=20000, seed=3, days=6, policies={policies}, threads=2)'
    p = subprocess.Popen(
        [sys.executable, "-c", SCRIPT.format(call=call)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "READY"
    time.sleep(after_s)  # well into the run
    sent = time.perf_counter()
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        raise AssertionError("the trial did not stop within 30 s of SIGINT")
    return p.returncode, out, err, time.perf_counter() - sent


def test_sigint_stops_a_trial_with_keyboard_interrupt():
    code, out, err, waited = run_and_interrupt('["hc20", "clinical", "recommended"]')
    assert code == 7, (code, out, err)
    assert "INTERRUPTED" in out, out
    assert "Panic" not in err and "panicked" not in err, err
    # The run would take about a minute; stopping takes one integrator step per worker.
    assert waited < 10, waited


def test_sigint_stops_a_trial_of_a_python_policy():
    # The callable runs on the trial's workers, which take the GIL for it.
    code, out, err, _ = run_and_interrupt('["hc20", lambda s: 20.0 if s["clock_min"] == 480 else 0.0]')
    assert "Panic" not in err and "panicked" not in err, err
    assert code == 7, (code, out, err)


def test_sigint_stops_a_two_year_mpc_run():
    # About 1.5 s on an idle core; interrupted a fifth of the way in.
    call = 'hpa.mpc(hpa.Patient("primary-hc"), "healthy", days=730)'
    code, out, err, waited = run_and_interrupt(None, call=call, after_s=0.3)
    assert code == 7, (code, out, err)
    assert "Panic" not in err and "panicked" not in err, err
    assert waited < 0.6, waited  # the whole run would take about 1.2 s more
