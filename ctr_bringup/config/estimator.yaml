# The estimator node (ctr_estimator): intrinsic force sensing (Ch. 3) from the tracked tip.
# `ctr launch` starts from these values and sets the scenario's model and method on top.
/ctr/estimator:
  ros__parameters:
    prb_file: ctr_inner_30dof       # a `ctr prb fit -o` file or a shipped model's name
    method: proposed                # proposed | constant | prb_statics | continuum
    eta: 0.5                        # tuning variable of Eq. (3.6)
    mode: realtime                  # realtime | lockstep
    warmup_q3: 0.02                 # m, exposed length to prepare at start (0: none)
