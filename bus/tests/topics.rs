//! A loop topic admits one publisher, whoever created its service: a process that creates
//! `state` or `command` first, for more publishers, is refused by quadloop's processes instead of
//! being let in beside them.

use bus::{Bus, BusError, Domain, StateSample, Topic};
use iceoryx2::prelude::*;

#[test]
fn a_loop_topic_created_for_more_publishers_by_another_process_is_refused() {
    let domain = Domain::new(&format!("wide{}", std::process::id())).unwrap();
    // The forger opens the topic first, with settings iceoryx2 finds compatible with ours but
    // room for four publishers.
    let node = NodeBuilder::new()
        .config(&domain.config())
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&domain.service_name(Topic::State)).unwrap();
    let _wide = node
        .service_builder(&name)
        .publish_subscribe::<StateSample>()
        .max_publishers(4)
        .max_subscribers(64)
        .max_nodes(64)
        .history_size(1)
        .subscriber_max_buffer_size(4096)
        .enable_safe_overflow(true)
        .create()
        .unwrap();

    let plant = Bus::open(&domain, "plant").unwrap();
    match plant.outbox::<StateSample>() {
        Err(BusError::TopicWidened { admits, ours, .. }) => assert_eq!((admits, ours), (4, 1)),
        Err(e) => panic!("refused for another reason: {e}"),
        Ok(_) => panic!("a state topic admitting four publishers was used"),
    }
    // A reader is refused too: it would watch a flight anyone may write into.
    assert!(matches!(
        plant.polled_inbox::<StateSample>(bus::Depth::Every),
        Err(BusError::TopicWidened { .. })
    ));
    drop((plant, _wide, node));
    // iceoryx2 leaves the domain's management segment; the test leaves nothing.
    let left = bus::cleanup::remove_leftovers(&domain).unwrap();
    assert!(
        left.remaining_files.is_empty(),
        "{:?}",
        left.remaining_files
    );
}
