"""rosbag2-compatible mcap bags: writer, reader, repair, recorder node, replay and bag tools."""
