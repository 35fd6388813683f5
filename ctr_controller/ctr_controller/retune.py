"""Bumpless changes of the control law's gains while it runs (Eq. 4.7-4.8).

The laws are in velocity form: the integral terms K_i int e_f and K'_i int e_x are part of the
commanded task velocity. Changing K_i alone would step that velocity by dK_i int e; changing
K_p by dK_p e. :func:`retune` rescales the integrators instead, so that the output for the last
tick's errors is the same with the new gains (bumpless transfer): with e the last force error,

    K_i' I' = K_i I + (K_p - K_p') e,

and for the tangential position loop K'_i' I' = K'_i I (its proportional step is one gain
times a sub-micrometre error: left as it is). An integral gain set to 0 while its integrator
holds a value cannot keep the output: refused with the reason. (Without an integral gain
before and after, a proportional change steps the command: there is nothing to absorb it.)
"""
import dataclasses

from ctr_sim.validate import InputError

#: The gains a run may change (names of ``ctr_controller.laws.Gains``).
TUNABLE = ("force_kp", "force_ki", "force_kd", "position_kp", "position_ki", "normal_kp")


def retune(law, **changes) -> None:
    """Set ``law``'s gains to ``changes`` (``name=value``, see :data:`TUNABLE`) bumplessly.

    ``law`` is a ``ctr_controller.laws.IndirectHybridLaw``. Raises InputError naming the gain
    when the change cannot keep the output continuous (an integral gain to 0 with a held
    integral) or the value is not a gain.
    """
    for name in changes:
        if name not in TUNABLE:
            raise InputError(f"gains: expected one of {' | '.join(TUNABLE)}, got {name!r}")
    old = law.gains
    new = dataclasses.replace(old, **{k: float(v) for k, v in changes.items()})  # checks >= 0
    error = law.previous_force_error or (0.0, 0.0)
    held = [old.force_ki * i + selected * (old.force_kp - new.force_kp) * e
            for i, e, selected in zip(law.force_integral, error, law.architecture.force)]
    if new.force_ki > 0.0:
        force_integral = tuple(h / new.force_ki for h in held)
    elif old.force_ki > 0.0 and any(law.force_integral):
        raise InputError("force_ki: 0 while the force integrator holds a value would step the "
                         "command; set it with the node stopped")
    else:
        force_integral = law.force_integral
    position_integral = law.position_integral
    if new.position_ki != old.position_ki:
        if new.position_ki > 0.0:
            position_integral = (position_integral[0],
                                 old.position_ki * position_integral[1] / new.position_ki)
        elif position_integral[1]:
            raise InputError("position_ki: 0 while the position integrator holds a value would "
                             "step the command; set it with the node stopped")
    law.gains = new
    law.force_integral = force_integral
    law.position_integral = position_integral
