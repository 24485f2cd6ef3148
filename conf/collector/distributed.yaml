# Collection on Ray workers (pip install ".[distributed]"): collector.workers workers, each
# stepping env.n_envs / workers of the worlds; collector.ray_address joins a running cluster.
defaults: [schema, _self_]
mode: distributed
