"""Training: the shared loop (:mod:`~patriot.training.engine`), the three model tasks
(:mod:`~patriot.training.tasks`), validated with the pycocotools metrics of
:mod:`patriot.evaluation.coco_scores`. The recipes (exact commands) live in ``references/``."""
