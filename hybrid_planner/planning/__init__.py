"""plan(): the stage order, the candidates, the fallbacks, via points and re-planning; the
results they return."""
