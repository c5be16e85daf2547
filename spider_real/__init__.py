"""spider_real package."""
