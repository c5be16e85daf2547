"""spider_sim package."""
