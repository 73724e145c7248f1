"""Study folders: schema, build, stages, runner, manifest, executors."""
