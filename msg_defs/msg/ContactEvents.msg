# Contacts seen in one publishing period.
std_msgs/Header header
ContactEvent[] events
