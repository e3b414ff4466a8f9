"""Studies: the analyses behind the results pages, each a command that reads recorded datasets or result files.

    python -m lightning_module.studies.grip_causes DATASET
        Which physical causes decide a grasp within one object (hold force, pad force, lever arm of the centre of
        mass, print area), and which sensor sees each: within-object AUROC per quantity, and a Coulomb force / mass
        baseline on the trainer's folds.
    python -m lightning_module.studies.gentle_offline CANDIDATES --predictor NAME=PATH ...
    python -m lightning_module.studies.gentle_offline --deployable RUN.json [--rule RULE=SOURCE ...]
        How gently grasp selection can grip: the force-choosing rules replayed offline at each tau, on recorded
        squeeze-level candidates or on deployable runs' squeeze tests, beside the strongest fixed force.
    python -m lightning_module.studies.selection_table --deployable RUN.json [--restore RUN.json] [--clean RUN.json]
        How the predictor's grasp choice compares with the detector's first choice, first valid, random, oracle and
        the clean analytic planner on the same scenes: one table per split, object-resampled intervals.
    python -m lightning_module.studies.selection_headroom RUN.json [--k K ...]
        How much choosing among the detector's first K candidates could gain over first valid at most.

Every JSON input may also be gzip-compressed (``.json.gz``); `maniskill_tactile.grasp_selection.results.read_result` reads both.
"""
