"""What is built on the loop: ``mmbc reproduce`` (studies, figures) and ``mmbc bench``."""
