"""geomanip.llm."""
