"""Bring-up of the FDA graph: recorder, run orchestration, summaries, benchmarks."""
