"""The stages of a study, one declaration each (see :mod:`gearhbm.study.stages.registry`)."""
