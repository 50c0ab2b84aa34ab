"""rospy adapters (nodes) around the core library; imported only by the node scripts and rostests."""
