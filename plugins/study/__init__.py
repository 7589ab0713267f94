"""The study's commands: ``reproduce`` (the sweep), ``chart`` (speed against accuracy), ``stability-map``,
``plot`` (the study's figures) and ``bench squeeze``."""
