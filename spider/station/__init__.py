"""The station: the original design's control panel as a web page served beside the loop (`spider station`)."""
