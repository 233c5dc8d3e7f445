"""The machine a benchmark runs on, for the first line of its report, how a benchmark's
``main`` is run and how an FMU under test is started (shared by the scripts in benchmarks/,
which import it as ``machine``: a script's folder is on its sys.path)."""

from __future__ import annotations

import os
import platform
import signal
import sys

import numpy as np


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux), else what the platform module knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_info(*extra: str) -> str:
    """One line: platform | CPU | logical CPUs | Python | numpy, then ``extra`` (e.g. other
    packages' versions), each after a " | "."""
    return " | ".join(
        [
            platform.platform(),
            cpu_model(),
            f"{os.cpu_count()} logical CPUs",
            f"Python {platform.python_version()}",
            f"numpy {np.__version__}",
            *extra,
        ]
    )


def started_fmu2(
    fmu_dir: str, md, model_identifier: str, instance: str, enumeration: str, item: str
):
    """fmpy's FMU2Slave of the FMU unzipped in ``fmu_dir`` (``md``: its model description),
    instantiated and initialised with its Enumeration parameter ``enumeration`` set to the item
    named ``item``."""
    from fmpy.fmi2 import FMU2Slave

    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=fmu_dir,
        modelIdentifier=model_identifier,
        instanceName=instance,
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    variable = next(v for v in md.modelVariables if v.name == enumeration)
    items = {i.name: int(i.value) for i in variable.declaredType.items}  # by its item
    fmu.setInteger([variable.valueReference], [items[item]])
    fmu.exitInitializationMode()
    return fmu


def run_main(main) -> None:
    """Run a benchmark's ``main()`` and exit with what it returns (None: 0), as the cosim
    command ends: piped into a reader that stops early (``| head``) quietly, on Ctrl-C or a run
    that fails with one line (exit 1), on a bad scenario with its message (exit 2); no
    traceback."""
    script = os.path.basename(sys.argv[0])
    errors = _load_command_errors()
    if errors is None:  # Ctrl-C while they loaded
        sys.exit(_interrupted(script))
    EXIT_FAILED, EXIT_USAGE, silence_stdout, NotFoundError, ScenarioError, SimulationError = errors
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:  # the reader is gone: nothing more to say, nowhere to say it
        silence_stdout()
        code = EXIT_FAILED
    except KeyboardInterrupt:
        code = _interrupted(script)
    except SimulationError as exc:  # a run inside the benchmark: Ctrl-C, or a unit failed
        if exc.interrupted:
            code = _interrupted(script)
        else:
            print(f"{script}: {exc}", file=sys.stderr)
            code = EXIT_FAILED
    except (ScenarioError, NotFoundError) as exc:  # a bad scenario, or none of that name
        print(f"{script}: {exc}", file=sys.stderr)
        code = EXIT_USAGE
    sys.exit(code)


def _load_command_errors():
    """What run_main catches, from the modules that define it (pydantic's models: a second or
    more on a loaded machine), loaded with SIGINT held as the cosim command loads
    (cosim/app/entry.py): a Ctrl-C meanwhile would surface inside an import as a traceback.
    None if Ctrl-C came meanwhile."""
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    try:
        from cosim.app.cli import EXIT_FAILED, EXIT_USAGE, silence_stdout
        from cosim.app.locations import NotFoundError
        from master.scenario import ScenarioError
        from master.schedule import SimulationError
    except KeyboardInterrupt:  # before the handler was in place
        return None
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed:
        return None
    return EXIT_FAILED, EXIT_USAGE, silence_stdout, NotFoundError, ScenarioError, SimulationError


def _interrupted(script: str) -> int:
    from cosim.app.cli import EXIT_FAILED

    print(f"{script}: interrupted", file=sys.stderr)
    return EXIT_FAILED


class CtrlCBetweenRuns:
    """Ctrl-C taken between a benchmark's runs: inside the block a press is remembered and
    raised as KeyboardInterrupt at the next :meth:`check` (raised where it comes, inside an
    engine's native code or a finalizer, it turns into that library's errors or is dropped);
    a second press raises at once. A run of the twin takes Ctrl-C itself (its master stops
    the run and the benchmark ends with it)."""

    def __init__(self):
        self.pressed = False
        self._block = None

    def check(self) -> None:
        if self.pressed:
            raise KeyboardInterrupt

    def _press(self) -> None:
        if self.pressed:
            raise KeyboardInterrupt
        self.pressed = True
        print("Ctrl-C: stopping after this run (again: at once)", file=sys.stderr)

    def __enter__(self) -> "CtrlCBetweenRuns":
        from master.run import on_interrupt

        self._block = on_interrupt(self._press)
        self._block.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._block.__exit__(*exc)
