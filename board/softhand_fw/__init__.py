"""softhand firmware: contact-force estimation and PI force control for a 3-finger soft hand.

One file per stage on the path from ADC counts to valve duty; see board/README.md "Following a sample".
"""
