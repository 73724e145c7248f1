"""The stages of a study, one declaration each.

Every module here (except ``base``, ``percase`` and ``registry``) exports ``STAGES``, a tuple of
:class:`gearhbm.study.stages.base.Stage`; :mod:`gearhbm.study.stages.registry` collects them
and orders them by ``after``. To add a stage: a module with its ``STAGES`` (and the section of
the study schema it reads); ``per_case=True`` also runs it inside every case (list it in
``percase``).
"""
