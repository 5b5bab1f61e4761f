"""Checks a scenario against exactly what its FMUs accept, before any simulation.

The scenario loader checks each value against the range modelDescription.xml
declares; some limits only the FMU knows (one parameter against another: the
unsprung masses against the total mass, the membership peaks of the fuzzy
controller in order, the rear axle behind the CG). Here every FMU is
instantiated with the scenario's parameters and initialised once; a refusal
becomes a ScenarioError naming the scenario file, the key that set the
parameters the FMU names, and the FMU's own message. The instances are the
master's pooled ones: after the check each is terminated and reset, and the
run that follows takes it over instead of instantiating it again.
"""

from __future__ import annotations

import re

from .fmu import SimulationError, instance
from .layout import changed_params
from .scenario import SECTION_PARAMS, Scenario, ScenarioError

_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _keys_for(scn: Scenario, comp: str, message: str) -> list[str]:
    """The scenario keys that set the parameters of `comp` named in the FMU's message."""
    variables = scn.system.components[comp].variables
    named = [w for w in dict.fromkeys(_WORD.findall(message)) if w in variables]
    # a file the FMU could not read is named by its path, not by the parameter
    named += [v for v, x in scn.parameters[comp].items()
              if isinstance(x, str) and len(x) > 1 and x in message and v not in named]
    raw = scn.raw
    keys = []
    for var in named:
        name = f"{comp}.{var}"
        for table in ("parameters", "scale"):
            if name in raw.get(table, {}):
                keys.append(f'{table}."{name}"')
        if name in SECTION_PARAMS:
            keys.append(SECTION_PARAMS[name])
        if comp == "driver" and var in raw.get("driver", {}):
            keys.append(f"driver.{var}")
    return list(dict.fromkeys(keys))


def check_initialisation(scn: Scenario) -> None:
    """Initialise each FMU with the scenario's parameters; ScenarioError with the FMU's reason if one refuses."""
    for name, comp in scn.system.components.items():
        inst = instance(scn.system, name)
        ok = False
        try:
            inst.start(reuse=True)
            inst.check("fmi2SetupExperiment", inst.f_setup(inst.c, 0, 0.0, scn.system.start_time, 0, 0.0))
            inst.set_values(changed_params(comp, scn.parameters[name]))
            inst.check("fmi2EnterInitializationMode", inst.f_enter(inst.c))
            inst.check("fmi2ExitInitializationMode", inst.f_exit(inst.c))
            inst.state = "initialized"
            ok = True
        except SimulationError as e:
            errors = [m for s, _, m in inst.log if s >= 2] or [str(e)]
            reason = "; ".join(errors)
            keys = _keys_for(scn, name, reason)
            where = f"key {', '.join(repr(k) for k in keys)}" if keys else "key 'parameters'"
            raise ScenarioError(f"{scn.path}: {where}: the {comp.model_identifier} FMU ({name}) refuses these "
                                f"parameters at initialisation: {reason}") from None
        finally:
            inst.finish(keep=ok)
