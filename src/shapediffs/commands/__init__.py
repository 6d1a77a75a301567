"""Command modules of the ``shapediffs`` CLI; each defines ``register(main)``."""
