"""The mission run: the runner, the run folder, captures and the time budget."""
