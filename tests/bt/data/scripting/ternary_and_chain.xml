<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Script code="a := 5; b := a &gt; 3 ? 'big' : 'small'; c := 1 &lt; a &lt; 10; d := 10 &gt; a &gt; 6"/>
  </BehaviorTree>
</root>
