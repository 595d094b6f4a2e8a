"""Training: the shared loop (:mod:`~patriot.training.engine`), the three model tasks
(:mod:`~patriot.training.tasks`) and the pycocotools validation metrics
(:mod:`~patriot.training.validation`). The recipes (exact commands) live in ``references/``."""
