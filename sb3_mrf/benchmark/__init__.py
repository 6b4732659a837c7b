"""Multi-seed benchmark of MRF against its baselines, every run through the RL Zoo: a tool beside the library.

    python -m sb3_mrf.benchmark --suite paper --seeds 5 --budget small [--envs ...] [--methods ...]
        [--jobs 2] [--backend ray [--address HOST:PORT]] [--out results/paper_small]

Each (env, method, seed) is one ``rl_zoo3 train`` subprocess with the shipped configs of ``hyperparams/``
(MRF knobs changed through the zoo's ``--hyperparams key:value``), its own log folder
``<out>/runs/<env>/<method>/seed<k>/`` and ``--eval-freq``/``--eval-episodes``, so that the zoo writes its
``evaluations.npz``. A run whose final model and ``evaluations.npz`` exist is not redone, so an interrupted
benchmark resumes and disjoint shards (``--envs``/``--seeds``/``--first-seed``) may share one ``--out``. Nor is
a run archived in ``<out>/raw.npz``, the small file that is committed where git ignores the run folders: on a
clean clone, a benchmark adds seeds and methods to the committed results and redoes none of them.

The runs go to ``--jobs`` local processes or, with ``--backend ray``, each to one Ray task on a local Ray or
on the cluster at ``--address``. A task trains in a scratch folder of its node and sends the run folder back
to ``<out>``, so the nodes need sb3-mrf installed but no shared file system.

Evaluation is on ``r_o``: the zoo's ``EvalCallback`` reads returns off the ``Monitor`` that
``make_vec_env`` puts *under* the yml's ``env_wrapper``, so the summed and potential shaping wrappers of
the ``sac_rs``/``sac_pbrs`` baselines change what the agent learns from, never what is scored
(``tests/test_benchmark.py`` checks it). MRF runs also use ``sb3_mrf.callbacks.BenchmarkDiagnosticsCallback``,
which writes lambda, similarity and every component's own evaluation on ``r_o`` to ``diagnostics.npz``. See
``docs/results.md``.

Modules, each importing only those after it:

- ``runner``: the CLI, the local process pool and the Ray backend, the provenance file ``versions.txt``
- ``aggregation``: the tables, the ``raw.npz`` archive, then the figures
- ``plots``: the figures
- ``methods`` (the env and method table, one zoo run per key) and ``records`` (a finished run and the
  statistics on it), imported by the others
- ``orso``: the algorithm of the ``orso`` baseline (``--algo orso``), which imports none of the others

What a zoo run itself imports by name (the wrapper and callbacks named in ``--hyperparams``) is in the library,
``sb3_mrf.wrappers`` and ``sb3_mrf.callbacks``, so a run never imports the harness; an ``orso`` run imports
``orso`` alone, a baseline rather than the product.
"""
