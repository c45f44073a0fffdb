"""``meshseg batch``: segment whole collections, in parallel, resumably.

* :mod:`~meshseg.batch.inputs` finds the meshes (files, folders, globs) and where
  each one's outputs go under the output folder;
* :mod:`~meshseg.batch.store` is the SQLite results store, one row per mesh,
  written only by the coordinating process;
* :mod:`~meshseg.batch.engine` runs one mesh (:func:`~meshseg.batch.engine.run_one`),
  estimates its peak memory, and runs many on an
  :class:`~meshseg.batch.engine.Executor` under a memory budget;
* :mod:`~meshseg.batch.command` is the subcommand: planning what to skip,
  progress, the summary and the CSV export.
"""
