"""Facts of the nuScenes format shared by the writer, the reader and the metrics (numpy only)."""
