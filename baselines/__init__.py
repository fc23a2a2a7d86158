"""Entry points for the baseline policies: training, evaluation and single runs.

The policies themselves live in the installed package (``swarmpc.policies``: ``zero``,
``goal_pd``, ``random``, ``dnmpc``, ``cbf_qp``, ``shielded:<spec>`` and the learned-policy
plug-ins), so every policy name loads from a wheel as well as from this checkout;
this folder holds the scripts, run from the repository root as ``python -m
baselines.<name> ...`` (see DEVELOPERS.md, "Policies and baselines/").
"""
